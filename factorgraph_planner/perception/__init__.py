"""Point clouds to obstacle models: reading and projecting clouds (`pointcloud`), the
tabletop segmentation (`segmentation`), the table box and object hulls with their SDF
(`models`), and the pipeline from a cloud or a scene's point-cloud obstacle (`pipeline`).
Root frame, metres."""
