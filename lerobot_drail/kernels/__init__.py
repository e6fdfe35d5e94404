"""C++ sources compiled on first use (see lerobot_drail.group_norm)."""
