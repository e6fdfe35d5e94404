"""Files on disk: atomic writes and their checks (`files`), single-writer locks (`locks`),
where repos live, with the resolution of a policy or dataset reference to a folder (`repos`), and
where the shipped `configs/` and `datasets_cards/` are (`package_files`)."""
