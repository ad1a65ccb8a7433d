"""Localization on the scaleless floorplan (paper III-C).

- :mod:`.model` -- the modified ResNet-18 autoencoder of III-C.1.
- :mod:`.contrastive` -- the InfoNCE loss on cosine similarity (III-C.1, Fig. 6).
- :mod:`.dataset` -- IV-B.1's training scans, IoU pair labels and corruptions.
- :mod:`.train` -- the two training stages and the shipped encoder.
- :mod:`.retrieval` -- ``f_learn`` node embeddings and top-K node retrieval (Fig. 10).
"""
