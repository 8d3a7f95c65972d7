"""`jiti_reach`: a tiny, fast, render-it-yourself reaching task in LeRobot's LIBERO observation layout."""
