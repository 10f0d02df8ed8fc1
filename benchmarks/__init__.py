"""The benchmarks, one home: ``solardeploy bench`` (:mod:`.bench`, its sections measured side by
side in one run), the C and C++ timing harnesses it uses, the standalone probes and before/after
comparisons (``python -m solardeploy.benchmarks.<name>``), and, in the checkout, the committed
figures (``results*.json``) and notes (``*.md``)."""
