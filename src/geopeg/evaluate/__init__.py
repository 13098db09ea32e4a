"""geopeg.evaluate"""
