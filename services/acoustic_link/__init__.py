"""Acoustic link emulator service: model in core.py/channel.py/params.py, fake in fake.py, shell in __main__.py."""
