"""The engines: the one entry, ``simulate`` (:mod:`._simulation`), and the three engines it
picks from: the per-run kernel, the block engine for batches and the fleet kernel, with
their plain NumPy references."""
