"""Drive protocol codecs: pure, stdlib only, used by both the daemon and the emulator."""
