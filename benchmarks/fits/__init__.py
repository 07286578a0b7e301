"""Gradients and fits: are the estimators right, are their errors calibrated, what does a fit cost?"""
