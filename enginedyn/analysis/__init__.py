"""Analyses on top of the models: modal analysis of the chain, multiple-scales slow flow."""
