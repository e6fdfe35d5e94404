"""Sweeps of training runs (`lerobot-drail-sweep`) and their report (`lerobot-drail-report`)."""
