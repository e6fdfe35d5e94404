"""Expert demonstrations as LeRobotDataset v3 folders: recording and fast loading.

Import the submodules directly: `writer` (the dataset schema and its atomic writer), `cards`
(dataset-card templates), `record` (recording a scripted expert), `load` (fast loading);
this package stays import-light so that loading does not pull in LeRobot's writer.
"""
