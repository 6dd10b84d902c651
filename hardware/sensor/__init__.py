"""The pocket's proximity (catch) sensor on a serial line."""
