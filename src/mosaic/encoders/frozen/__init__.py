"""Frozen pretrained encoders (run once, ahead of training, behind the feature cache); see
``mosaic.registry``."""
