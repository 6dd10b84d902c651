"""The stereo ball tracker's UDP stream: the datagram format and the client."""
