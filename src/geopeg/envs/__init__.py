"""geopeg.envs"""
