"""Raw robot recordings (video, audio, time series) -> per-behavior model inputs: resampling in time
(``preprocess``) and frozen-encoder extraction behind the feature cache (``extract``). The readers
of each layout are in ``mosaic.data.layouts``, the writers in ``mosaic.data.writers``, synthetic
data in ``mosaic.data.synthetic``."""
