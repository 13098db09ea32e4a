"""BC-RNN: an LSTM over the ``seq_len`` most recent frames (robomimic's BC-RNN)."""

from geopeg.policies.bc_rnn.config import BCRNNConfig
from geopeg.policies.bc_rnn.model import BCRNN
from geopeg.policies.registry import PolicyEntry

POLICY = PolicyEntry("bc-rnn", "BC-RNN", BCRNNConfig, BCRNN, (), order=20)
