//! The code generators of `fulcrum-plugin-api`, re-exported there (use them from it, not
//! from this crate): `#[plugin(KIND)]` turns a plain struct into a Fulcrum plugin (its
//! fields become the declared parameters, its doc comment the description, and the
//! library exports it), and `#[derive(Choice)]` makes an enum a text parameter restricted
//! to its variants.
//!
//! Everything here runs at compile time and checks what it can there (unit strings, one
//! kind, known keys), so that a mistake in a declaration is a compile error with a span,
//! not a refusal at load time.

use proc_macro::TokenStream;
use proc_macro2::{Span, TokenStream as Tokens};
use quote::{quote, ToTokens};
use syn::spanned::Spanned;
use syn::{parse_macro_input, Attribute, Data, DeriveInput, Expr, Fields, Ident, Lit, LitStr};

/// Makes a struct a plugin of one kind: `#[plugin(task)]`, `#[plugin(robot)]`, `#[plugin(source)]` or
/// `#[plugin(backend)]`, with optional `name = "..."` (default: the struct's name in
/// snake case) and `init = method` (a `fn(&mut self) -> Result<(), PluginError>` run after
/// the fields are filled, for checks and derived state).
///
/// Every field is a parameter unless marked `#[state]` (then it starts as
/// `Default::default()`). A parameter's doc comment is its description; `#[param(...)]`
/// takes `unit = "m/s"` (coherent SI), `default = ...` (none: the scene must give it),
/// `min = ...`, `max = ...` (inclusive), `above = ...`, `below = ...` (exclusive),
/// `positive` (> 0), `len = N` (a `Vec<f64>` of N elements when given), and
/// `name = "..."` (the scene's key, when it is not the field's name). The struct's doc comment is the plugin's description. The generated
/// code implements `Plugin` and exports the library's descriptor: one `#[plugin]` per
/// library.
#[proc_macro_attribute]
pub fn plugin(attr: TokenStream, item: TokenStream) -> TokenStream {
    let mut input = parse_macro_input!(item as DeriveInput);
    match expand_plugin(attr.into(), &mut input) {
        Ok(t) => t.into(),
        Err(e) => {
            let err = e.to_compile_error();
            quote!(#input #err).into()
        }
    }
}

/// Declares a plain struct's fields as a parameter set (`ParamSet`): for a plugin that
/// keeps its parameters in a struct of their own (`self.p.normal`) and writes its
/// `impl Plugin` by hand, with `const PARAMS = P::DECLS` and `P::read(params)?` in
/// `create`. Fields and their attributes as for `#[plugin]`.
#[proc_macro_derive(ParamSet, attributes(param, state))]
pub fn derive_param_set(item: TokenStream) -> TokenStream {
    let mut input = parse_macro_input!(item as DeriveInput);
    let api = api();
    let ident = input.ident.clone();
    let Data::Struct(data) = &mut input.data else {
        return syn::Error::new(ident.span(), "#[derive(ParamSet)] goes on a struct")
            .to_compile_error()
            .into();
    };
    match param_fields(&ident, &mut data.fields, false) {
        Ok((decls, construct)) => quote! {
            impl #api::ParamSet for #ident {
                const DECLS: &'static [#api::ParamDecl] = &[#(#decls),*];
                fn read(params: &#api::Params<'_>) -> ::core::result::Result<Self, #api::PluginError> {
                    ::core::result::Result::Ok(#construct)
                }
            }
        }
        .into(),
        Err(e) => e.to_compile_error().into(),
    }
}

/// The declarations of a struct's parameter fields and the expression that builds the
/// struct from a `params` reader in scope (`#[state]` fields from `Default`). `strip`
/// removes the helper attributes (an attribute macro re-emits the struct; a derive does
/// not).
fn param_fields(
    ident: &Ident,
    fields: &mut Fields,
    strip: bool,
) -> syn::Result<(Vec<Tokens>, Tokens)> {
    let (decls, construct, _) = param_fields_with_reads(ident, fields, strip)?;
    Ok((decls, construct))
}

/// A parameter field: its name, type and index in the declarations.
type ParamRead = (Ident, syn::Type, usize);

/// As [`param_fields`], and each parameter field with its type and index (for the
/// generated `reconfigure`).
fn param_fields_with_reads(
    ident: &Ident,
    fields: &mut Fields,
    strip: bool,
) -> syn::Result<(Vec<Tokens>, Tokens, Vec<ParamRead>)> {
    let api = api();
    let mut decls = Vec::new();
    let mut inits = Vec::new();
    let mut reads = Vec::new();
    let mut index = 0usize;
    let named = match fields {
        Fields::Named(f) => &mut f.named,
        Fields::Unit => return Ok((decls, quote!(#ident), reads)),
        Fields::Unnamed(f) => {
            return Err(syn::Error::new(
                f.span(),
                "parameters need names: use a struct with named fields",
            ))
        }
    };
    for field in named.iter_mut() {
        let fname = field.ident.clone().expect("named field");
        let is_state = field.attrs.iter().any(|a| a.path().is_ident("state"));
        let param_attrs: Vec<Attribute> = field
            .attrs
            .iter()
            .filter(|a| a.path().is_ident("param"))
            .cloned()
            .collect();
        if strip {
            field
                .attrs
                .retain(|a| !a.path().is_ident("param") && !a.path().is_ident("state"));
        }
        if is_state {
            if let Some(a) = param_attrs.first() {
                return Err(syn::Error::new(
                    a.span(),
                    "a #[state] field is not a parameter",
                ));
            }
            inits.push(quote!(#fname: ::core::default::Default::default()));
            continue;
        }
        decls.push(field_decl(&fname, &field.ty, &field.attrs, &param_attrs)?);
        let ty = &field.ty;
        inits.push(quote!(#fname: <#ty as #api::ParamField>::read(params, #index)?));
        reads.push((fname.clone(), ty.clone(), index));
        index += 1;
    }
    Ok((decls, quote!(#ident { #(#inits),* }), reads))
}

/// Makes a fieldless enum a text parameter whose choices are its variants in snake case
/// (`Facets` → `"facets"`; `#[choice(name = "...")]` on a variant renames it).
#[proc_macro_derive(Choice, attributes(choice))]
pub fn derive_choice(item: TokenStream) -> TokenStream {
    let input = parse_macro_input!(item as DeriveInput);
    match expand_choice(&input) {
        Ok(t) => t.into(),
        Err(e) => e.to_compile_error().into(),
    }
}

fn api() -> Tokens {
    quote!(::fulcrum_plugin_api)
}

fn snake_case(name: &str) -> String {
    let mut out = String::new();
    for (i, ch) in name.chars().enumerate() {
        if ch.is_uppercase() {
            if i > 0 {
                out.push('_');
            }
            out.extend(ch.to_lowercase());
        } else {
            out.push(ch);
        }
    }
    out
}

/// The doc comment of an item, lines trimmed; paragraphs separated by an empty line.
fn doc_lines(attrs: &[Attribute]) -> Vec<String> {
    let mut lines = Vec::new();
    for a in attrs {
        if !a.path().is_ident("doc") {
            continue;
        }
        if let syn::Meta::NameValue(nv) = &a.meta {
            if let Expr::Lit(syn::ExprLit {
                lit: Lit::Str(s), ..
            }) = &nv.value
            {
                lines.push(s.value().trim().to_string());
            }
        }
    }
    lines
}

/// The first paragraph of a doc comment, on one line.
fn first_paragraph(attrs: &[Attribute]) -> String {
    let lines = doc_lines(attrs);
    let para: Vec<&str> = lines
        .iter()
        .skip_while(|l| l.is_empty())
        .take_while(|l| !l.is_empty())
        .map(String::as_str)
        .collect();
    para.join(" ")
}

enum Kind {
    Robot,
    Task,
    Backend,
    Source,
}

/// What `#[plugin(...)]` says: the kind, and the optional `name` and `init`.
struct PluginArgs {
    kind: Kind,
    name: Option<LitStr>,
    init: Option<Ident>,
}

fn plugin_args(attr: Tokens) -> syn::Result<PluginArgs> {
    let mut kind: Option<Kind> = None;
    let mut name: Option<LitStr> = None;
    let mut init: Option<Ident> = None;
    let parser = syn::meta::parser(|meta| {
        let set_kind = |k: Kind, kind: &mut Option<Kind>| {
            if kind.is_some() {
                return Err(meta.error("one kind per plugin: robot, task, backend or source"));
            }
            *kind = Some(k);
            Ok(())
        };
        if meta.path.is_ident("robot") {
            set_kind(Kind::Robot, &mut kind)
        } else if meta.path.is_ident("task") {
            set_kind(Kind::Task, &mut kind)
        } else if meta.path.is_ident("backend") {
            set_kind(Kind::Backend, &mut kind)
        } else if meta.path.is_ident("source") {
            set_kind(Kind::Source, &mut kind)
        } else if meta.path.is_ident("name") {
            name = Some(meta.value()?.parse()?);
            Ok(())
        } else if meta.path.is_ident("init") {
            init = Some(meta.value()?.parse()?);
            Ok(())
        } else {
            Err(meta
                .error("expected `robot`, `task`, `backend`, `source`, `name = \"...\"` or `init = method`"))
        }
    });
    syn::parse::Parser::parse2(parser, attr)?;
    let Some(kind) = kind else {
        return Err(syn::Error::new(
            Span::call_site(),
            "say which kind of plugin: #[plugin(robot)], #[plugin(task)], #[plugin(backend)] or #[plugin(source)]",
        ));
    };
    Ok(PluginArgs { kind, name, init })
}

fn expand_plugin(attr: Tokens, input: &mut DeriveInput) -> syn::Result<Tokens> {
    let api = api();
    let PluginArgs { kind, name, init } = plugin_args(attr)?;
    if !input.generics.params.is_empty() {
        return Err(syn::Error::new(
            input.generics.span(),
            "a plugin type cannot be generic (the library exports one concrete type)",
        ));
    }
    let ident = input.ident.clone();
    let plugin_name = name
        .map(|n| n.value())
        .unwrap_or_else(|| snake_case(&ident.to_string()));
    let description = first_paragraph(&input.attrs);
    if description.is_empty() {
        return Err(syn::Error::new(
            ident.span(),
            "a plugin's doc comment is its description (`fulcrum plugins` prints it): \
             add `/// What it does.` above the struct",
        ));
    }
    let Data::Struct(data) = &mut input.data else {
        return Err(syn::Error::new(
            ident.span(),
            "#[plugin] goes on a struct whose fields are the parameters",
        ));
    };
    let (decls, construct, reads) = param_fields_with_reads(&ident, &mut data.fields, true)?;
    let reconfigure = reconfigure_body(&api, &reads, init.as_ref());
    let run_init = init.map(|m| quote!(me.#m()?;));
    let export_kind = export_kind(kind);
    Ok(quote! {
        #input

        impl #api::Plugin for #ident {
            const NAME: &'static str = #plugin_name;
            const DESCRIPTION: &'static str = #description;
            const PARAMS: &'static [#api::ParamDecl] = &[#(#decls),*];
            fn create(params: &#api::Params<'_>) -> ::core::result::Result<Self, #api::PluginError> {
                #[allow(unused_mut)]
                let mut me = #construct;
                #run_init
                ::core::result::Result::Ok(me)
            }
            #[allow(unused_variables)]
            fn reconfigure(&mut self, params: &#api::Params<'_>) -> ::core::result::Result<(), #api::PluginError> {
                #reconfigure
                ::core::result::Result::Ok(())
            }
        }

        #api::export_plugin!(#export_kind #ident);
    })
}

/// The generated `reconfigure` up to its `Ok(())`.
fn reconfigure_body(api: &Tokens, reads: &[ParamRead], init: Option<&Ident>) -> Tokens {
    // A live change: every parameter read first (one that does not read changes nothing),
    // swapped in, `init` re-run; if `init` refuses or panics, the old values go back and
    // `init` runs again on them, so the instance is as it was.
    let names: Vec<&Ident> = reads.iter().map(|(n, _, _)| n).collect();
    let read_exprs: Vec<Tokens> = reads
        .iter()
        .map(|(_, ty, i)| quote!(<#ty as #api::ParamField>::read(params, #i)?))
        .collect();
    let tmp: Vec<Ident> = reads
        .iter()
        .map(|(n, _, _)| Ident::new(&format!("__new_{n}"), n.span()))
        .collect();
    let old: Vec<Ident> = reads
        .iter()
        .map(|(n, _, _)| Ident::new(&format!("__old_{n}"), n.span()))
        .collect();
    let reinit = init.map(|m| reinit_or_restore(api, m, &names, &old));
    let keep_old = if init.is_some() {
        quote!(#(let #old = ::core::mem::replace(&mut self.#names, #tmp);)*)
    } else {
        quote!(#(self.#names = #tmp;)*)
    };
    quote! {
        #(let #tmp = #read_exprs;)*
        #keep_old
        #reinit
    }
}

/// `init` re-run on the new values; if it refuses or panics, the `old` values put back,
/// `init` run on them, and the refusal returned.
fn reinit_or_restore(api: &Tokens, m: &Ident, names: &[&Ident], old: &[Ident]) -> Tokens {
    // `init` runs under `catch_unwind` here (not only in the trampoline): a panic in it
    // must also put the old values back, or the instance would keep new parameters that
    // never set it up (reliability row 19: a refused change changes nothing).
    quote! {
        let __outcome = ::std::panic::catch_unwind(::std::panic::AssertUnwindSafe(|| self.#m()));
        let __refusal = match __outcome {
            ::core::result::Result::Ok(::core::result::Result::Ok(())) => None,
            ::core::result::Result::Ok(::core::result::Result::Err(e)) => Some(e),
            ::core::result::Result::Err(payload) => {
                let what = payload
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| payload.downcast_ref::<::std::string::String>().cloned())
                    .unwrap_or_else(|| "a panic".to_string());
                Some(#api::PluginError::new(::std::format!(
                    "`{}` panicked on the new values ({what}); the old ones are back",
                    ::core::stringify!(#m)
                )))
            }
        };
        if let Some(e) = __refusal {
            #(self.#names = #old;)*
            let _ = ::std::panic::catch_unwind(::std::panic::AssertUnwindSafe(|| self.#m()));
            return ::core::result::Result::Err(e);
        }
    }
}

/// The kind's word in `export_plugin!`.
fn export_kind(kind: Kind) -> Tokens {
    match kind {
        Kind::Robot => quote!(robot),
        Kind::Task => quote!(task),
        Kind::Backend => quote!(backend),
        Kind::Source => quote!(source),
    }
}

fn field_decl(
    fname: &Ident,
    ty: &syn::Type,
    attrs: &[Attribute],
    param_attrs: &[Attribute],
) -> syn::Result<Tokens> {
    let api = api();
    let doc = doc_lines(attrs)
        .into_iter()
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ");
    if doc.is_empty() {
        return Err(syn::Error::new(
            fname.span(),
            "a parameter's doc comment is its description (`fulcrum plugins --describe` \
             prints it): add `/// What it is, in which frame.` above the field",
        ));
    }
    let mut key = fname.to_string();
    let mut chain = Vec::new();
    for a in param_attrs {
        a.parse_nested_meta(|meta| {
            if meta.path.is_ident("unit") {
                let s: LitStr = meta.value()?.parse()?;
                let d = fulcrum_types::Dimension::of_si_unit(&s.value())
                    .map_err(|e| syn::Error::new(s.span(), e))?;
                let bits = d.0;
                chain.push(quote!(.unit(#api::Dimension(#bits))));
            } else if meta.path.is_ident("default") {
                let e: Expr = meta.value()?.parse()?;
                chain.push(default_call(&e));
            } else if meta.path.is_ident("min") {
                let e: Expr = meta.value()?.parse()?;
                chain.push(quote!(.min((#e) as f64)));
            } else if meta.path.is_ident("max") {
                let e: Expr = meta.value()?.parse()?;
                chain.push(quote!(.max((#e) as f64)));
            } else if meta.path.is_ident("above") {
                let e: Expr = meta.value()?.parse()?;
                chain.push(quote!(.above((#e) as f64)));
            } else if meta.path.is_ident("below") {
                let e: Expr = meta.value()?.parse()?;
                chain.push(quote!(.below((#e) as f64)));
            } else if meta.path.is_ident("len") {
                let e: syn::LitInt = meta.value()?.parse()?;
                chain.push(quote!(.len(#e)));
            } else if meta.path.is_ident("positive") {
                chain.push(quote!(.positive()));
            } else if meta.path.is_ident("name") {
                let s: LitStr = meta.value()?.parse()?;
                key = s.value();
            } else {
                return Err(meta.error(
                    "expected `unit = \"...\"`, `default = ...`, `min = ...`, `max = ...`, \
                     `above = ...`, `below = ...`, `positive`, `len = N` or `name = \"...\"`",
                ));
            }
            Ok(())
        })?;
    }
    let ty = ty.to_token_stream();
    Ok(quote!(<#ty as #api::ParamField>::DECL.named(#key, #doc) #(#chain)*))
}

/// The `ParamDecl` setter for a default, chosen by the form of the expression.
fn default_call(e: &Expr) -> Tokens {
    match e {
        Expr::Lit(syn::ExprLit {
            lit: Lit::Str(_), ..
        }) => quote!(.default_text(#e)),
        Expr::Lit(syn::ExprLit {
            lit: Lit::Bool(_), ..
        }) => quote!(.default_bool(#e)),
        Expr::Array(_) | Expr::Repeat(_) => quote!(.default_vector(&#e)),
        _ => quote!(.default_number((#e) as f64)),
    }
}

fn expand_choice(input: &DeriveInput) -> syn::Result<Tokens> {
    let api = api();
    let ident = &input.ident;
    let Data::Enum(data) = &input.data else {
        return Err(syn::Error::new(
            ident.span(),
            "#[derive(Choice)] goes on an enum of fieldless variants",
        ));
    };
    let mut names = Vec::new();
    let mut arms = Vec::new();
    let mut back = Vec::new();
    for v in &data.variants {
        if !matches!(v.fields, Fields::Unit) {
            return Err(syn::Error::new(v.span(), "a choice is a fieldless variant"));
        }
        let mut text = snake_case(&v.ident.to_string());
        for a in v.attrs.iter().filter(|a| a.path().is_ident("choice")) {
            a.parse_nested_meta(|meta| {
                if meta.path.is_ident("name") {
                    let s: LitStr = meta.value()?.parse()?;
                    text = s.value();
                    Ok(())
                } else {
                    Err(meta.error("expected `name = \"...\"`"))
                }
            })?;
        }
        let vi = &v.ident;
        arms.push(quote!(#text => ::core::result::Result::Ok(#ident::#vi)));
        back.push(quote!(#ident::#vi => #text));
        names.push(text);
    }
    let choices = names.join("|");
    let listed = names.join(", ");
    Ok(quote! {
        impl #api::ParamField for #ident {
            const DECL: #api::ParamDecl = #api::ParamDecl::field(#api::ParamType::Text).choices(#choices);
            fn read(params: &#api::Params<'_>, index: usize) -> ::core::result::Result<Self, #api::PluginError> {
                let text = params.text_at(index)?;
                match text {
                    #(#arms,)*
                    other => ::core::result::Result::Err(#api::PluginError::new(::std::format!(
                        "`{}` = \"{}\" is not one of: {}", params.name_at(index), other, #listed
                    ))),
                }
            }
        }

        impl #ident {
            /// The scene's name for this choice.
            pub fn choice_name(&self) -> &'static str {
                match self {
                    #(#back,)*
                }
            }
        }
    })
}
