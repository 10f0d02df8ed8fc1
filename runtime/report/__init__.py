"""What a run shows a reader: the summary and trajectory files, the figures, the 3-D view, the
animation, the requirements and their verdict, the self-contained report.html and its PDF, and the
shapes of the files read back."""
