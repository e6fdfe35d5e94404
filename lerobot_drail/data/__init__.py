"""Expert demonstrations as LeRobotDataset v3 folders: recording and fast loading.

Import the submodules directly (`lerobot_drail.data.record`, `lerobot_drail.data.load`);
this package stays import-light so that loading does not pull in LeRobot's writer.
"""
