"""The paper's navigation benchmark: 60 generated mazes run in VizDoom (supplementary section 5)."""
