"""Simulated worlds and robots: where the current images of a hybrid or real task come from."""
