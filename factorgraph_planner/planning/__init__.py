"""Inference: the trajectory problem and its solve (`problem`), and the iSAM2 replanner
(`replan`)."""
