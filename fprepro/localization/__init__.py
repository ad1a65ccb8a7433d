"""Localization on the scaleless floorplan (paper III-C).

- :mod:`.model` -- the modified ResNet-18 autoencoder of III-C.1.
- :mod:`.contrastive` -- the InfoNCE loss on cosine similarity (III-C.1, Fig. 6).
- :mod:`.dataset` -- IV-B.1's training scans, IoU pair labels and corruptions.
- :mod:`.train` -- the two training stages.
- :mod:`.encoder` -- the shipped encoder as a :class:`fprepro.stages.SceneEncoder`.
- :mod:`.retrieval` -- ``f_learn`` node embeddings and top-K node retrieval (Fig. 10).
- :mod:`.sift_pose` -- SIFT + RANSAC similarity pose (III-C.2, Fig. 7).
- :mod:`.particle_filter` -- the GPS-like particle filter and the online scale estimate (III-C.3).
- :mod:`.amcl` -- the AMCL baseline of Table II, as nav2 runs it.
"""
