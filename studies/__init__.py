"""The paper's experiments, one module each, plus shared plotting."""
