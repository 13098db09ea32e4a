"""geopeg.objects"""
