"""PyBullet: execution of a plan (`simulation`), the depth camera (`camera`), pictures
(`figures`) and the reactive run (`react`)."""
