"""Pictures of a run: ``render`` (images and a movie) and ``preview`` (one picture)."""
