"""ABB Externally Guided Motion: the codec over abb-robot-client's messages and our endpoint."""
