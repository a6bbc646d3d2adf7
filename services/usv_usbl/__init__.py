"""USBL fix service (USV): maths in fixmodel.py, pose buffers in pose_buffer.py, core in core.py, shell in __main__.py."""
