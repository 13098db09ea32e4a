"""geopeg.expert"""
