"""Trainable modality encoders (feature-vector MLPs, the signal ResNet-18); see
``mosaic.registry``."""
