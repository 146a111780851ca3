"""The loop: the runners (in process, :mod:`.closed_loop`, several axes, :mod:`.multi_axis`;
over a link, :mod:`mpc.loop.remote`), the participants' checks (:mod:`.participants`), the guard of
the measurements (:mod:`.guards`), the metrics, the references and paths, the presets that
build the paper's controllers by name, and the heap hygiene of a running loop."""
