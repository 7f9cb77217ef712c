"""USD input and output: the only package in usdbody that imports pxr."""
