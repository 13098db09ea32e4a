"""geopeg.report"""
