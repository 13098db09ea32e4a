"""geopeg.train"""
