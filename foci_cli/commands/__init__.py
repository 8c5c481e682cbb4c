"""One module per command or command group; each defines `attach(app)`. Imports stay light:
heavy libraries (torch, sapien, open3d) are imported inside the command functions."""
