"""Heat transfer between particles and with mesh heat baths: conduction 2 k a through the contact
area, Joule heat as the source, explicit integration within its stability limit [K, W, J].

It may import `geometry`, `network` (the shared contact-area law), `materials`, `scene` and
`errors`; the DEM drives it, it does not import the DEM.
"""
