"""The results: one vehicle's and a fleet's, their shared output, and one run-folder writer
and reader for N vehicles."""
