"""C++ sources compiled on first use (see lerobot_drail.blocks.group_norm)."""
