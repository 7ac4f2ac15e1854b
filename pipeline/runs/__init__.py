"""The run format: episode files (format, codec, writer, reader, checker, salvage), the manifest, the
run directory that owns them, and an evaluation's trials file. Every stage reads and writes runs
through this package only."""
