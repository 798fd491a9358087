"""wsn_ranging_driver."""
