"""Files on disk: atomic writes and their checks (`files`), single-writer locks (`locks`) and
where repos live, with the resolution of a policy or dataset reference to a folder (`repos`)."""
