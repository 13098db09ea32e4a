"""ACT (Zhao et al., RSS 2023): a transformer encoder-decoder that predicts chunks of actions,
trained as the decoder of a CVAE whose encoder sees the demo's chunk."""
