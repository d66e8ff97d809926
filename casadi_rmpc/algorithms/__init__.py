"""The text's learning and application algorithms, composed from the library's layers: LRBF (Ch. 7),
ICL (Ch. 8), the Lipschitz adaptive MPC (Ch. 5), the cup-and-ball catch (Ch. 9) and the
leader-follower transport (Ch. 10). Each module holds its controller, its episode (a ``run_loop``
task or the text's iteration) and the picklable campaign job that ``experiments.run_campaign``
fans out."""
