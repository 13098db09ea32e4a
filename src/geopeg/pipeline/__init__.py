"""geopeg.pipeline"""
