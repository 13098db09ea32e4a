"""geopeg.data"""
