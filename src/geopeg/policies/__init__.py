"""geopeg.policies"""
