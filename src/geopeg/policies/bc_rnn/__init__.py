"""BC-RNN: an LSTM over the ``seq_len`` most recent frames (robomimic's BC-RNN)."""
