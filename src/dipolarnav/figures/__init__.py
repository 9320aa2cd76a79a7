"""The figures: static (Matplotlib), the interactive viewer (Plotly) and animations, each
drawing N vehicles, of which one is the common case."""
