"""Problems of the paper, composed from transcription pieces."""
