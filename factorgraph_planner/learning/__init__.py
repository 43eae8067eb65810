"""Learning from demonstrations: the human reach data (`demos`), imitation by a ProMP
(`imitation`), the weights of the factor families by inverse planning (`inverse`) and the
ingestion of demonstrations for it (`demonstrations`)."""
