"""The run folder (docs/output-format.md): every file name (``folder``), frames and summary
(``frames``), exports, checkpoints and a finished run's record."""
