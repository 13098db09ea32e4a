"""geopeg.sim"""
