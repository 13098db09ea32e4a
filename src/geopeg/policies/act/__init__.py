"""ACT (Zhao et al., RSS 2023): a transformer encoder-decoder that predicts chunks of actions,
trained as the decoder of a CVAE whose encoder sees the demo's chunk."""

from geopeg.policies.act.config import PRESETS, ACTConfig
from geopeg.policies.act.model import ACTPolicy
from geopeg.policies.registry import PolicyEntry

POLICY = PolicyEntry("act", "ACT", ACTConfig, ACTPolicy, PRESETS, order=40)
